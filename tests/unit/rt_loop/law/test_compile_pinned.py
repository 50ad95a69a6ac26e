"""Content hashes and packed arrays of a fixed set of laws, pinned: they must never change.

Hashes sit in users' campaign databases; the packed arrays are what the kernel runs. The
laws come from a seeded numpy generator in this file (every input kind, odd spellings,
operator subsets with repeats, signed zeros and extreme constants) plus the benchmark laws.
"""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from bench._laws import law_a, law_b, law_c
from protocol import codec
from protocol.law import OPERATOR_NAMES, LawSpec
from protocol.messages import Evaluate
from rt_loop.law.compile import OFF_SPEC, CompiledLaw, compile_law

SPECIAL_CONSTANTS = [
    0.0,
    -0.0,
    5e-324,
    -2.2250738585072014e-308,
    1.7976931348623157e308,
    1.0 / 3.0,
    2.0,
    -7.0,
]


def _input_names() -> list[str]:
    names = (
        [f"s'{i}" for i in range(1, 17)]
        + [f"sbar{i}" for i in range(1, 17)]
        + [f"s{i}" for i in range(1, 17)]
    )
    names += [f"shat{i}_{k}" for i in range(1, 17) for k in range(1, 6)]
    return names + [f"h{j}" for j in range(1, 10)]


def _spelling(rng: np.random.Generator, name: str) -> str:
    """The canonical name, or (sometimes) an accepted variant: zero-padded numbers, spaces."""
    choice = rng.integers(6)
    if choice == 0:
        return f" {name} "
    if choice == 1 and name[-1].isdigit():
        head = name.rstrip("0123456789")
        return f"{head}0{name[len(head) :]}"
    return name


def random_spec(seed: int) -> LawSpec:
    """One seeded law; odd seeds draw Morlet-heavy input lists (many (sensor, filter) pairs)."""
    rng = np.random.default_rng(seed)
    pool = _input_names()
    morlet = [n for n in pool if n.startswith("shat")]
    n_inputs = int(rng.integers(1, 15))
    source = morlet if seed % 2 else pool
    inputs = [_spelling(rng, source[int(i)]) for i in rng.integers(len(source), size=n_inputs)]
    if rng.random() < 0.5:
        operators = list(OPERATOR_NAMES)
    else:
        operators = [OPERATOR_NAMES[int(i)] for i in rng.integers(8, size=int(rng.integers(1, 10)))]
    n_constants = int(rng.integers(0, 9))
    constants = [
        SPECIAL_CONSTANTS[int(rng.integers(len(SPECIAL_CONSTANTS)))]
        if rng.random() < 0.3
        else float(rng.normal())
        for _ in range(n_constants)
    ]
    n_outputs = 4 if rng.random() < 0.35 else 1
    n_registers = n_inputs + n_outputs + n_constants
    n_rows = int(rng.integers(0, 61))
    high = np.array([n_registers, n_registers, len(operators), n_inputs + n_outputs])
    rows = [(a, b, c, d) for a, b, c, d in rng.integers(0, high, size=(n_rows, 4)).tolist()]
    return LawSpec(
        instructions=rows, operators=operators, constants=constants, inputs=inputs, n_outputs=n_outputs
    )


def _long_spec() -> LawSpec:
    """256 instructions over 256 constants: the largest register file a law may have."""
    rng = np.random.default_rng(99)
    inputs = [f"s'{i}" for i in range(1, 13)] + [f"shat{i}_{k}" for i in range(1, 5) for k in range(1, 6)]
    n_registers = len(inputs) + 4 + 256
    high = np.array([n_registers, n_registers, 8, len(inputs) + 4])
    rows = [(a, b, c, d) for a, b, c, d in rng.integers(0, high, size=(256, 4)).tolist()]
    return LawSpec(instructions=rows, constants=rng.normal(size=256).tolist(), inputs=inputs, n_outputs=4)


def pinned_specs() -> list[LawSpec]:
    """The laws whose results are pinned below, in order."""
    return [law_a(), law_b(), law_c(), OFF_SPEC, _long_spec()] + [random_spec(seed) for seed in range(150)]


def compiled_digest(spec: LawSpec, law: CompiledLaw) -> str:
    """Digest of every CompiledLaw field and of the law's effective-code facts."""
    h = hashlib.sha256()
    for array in (law.law_i, law.law_f):
        h.update(f"{array.dtype.str}{array.shape}{array.flags.c_contiguous}".encode())
        h.update(array.tobytes())
    facts = (
        law.law_hash,
        law.n_outputs,
        law.inputs_read,
        law.n_effective,
        spec.effective_rows(),
        [spec.effective_rows([e]) for e in range(spec.n_outputs)],
        sorted(spec.registers_read()),
        spec.inputs_read(),
        spec.reads_only_harmonics(),
        spec.canonical_program(),
    )
    h.update(repr(facts).encode())
    return h.hexdigest()[:24]


# Recorded from the code before the compile fast path; five of these laws read Morlet pairs
# whose order in law_i follows the set iteration order of the read registers, not sorted order.
PINNED: list[tuple[str, str]] = [
    ("fd8cb630c656bb173e4a52cea9ba64dd", "82a9acbb5eeb7299a5d4393a"),
    ("844157bc6630fd7cf631a58b73df64d0", "94bfa7b0a116841aad7f91dc"),
    ("87db9cb49d0d7658e4b28c82ec8ad51d", "b8865d1534452243dd63f5d1"),
    ("00aba0b9a8e25aa63be839491ac10651", "c9d7fabfb6bfbaf87cd7ba6f"),
    ("94f867f3a00a04f9e913d6e04dcca2d7", "8585c9a3ab2b2f3ea82b517c"),
    ("ae7d9e328b25c3d2e3dda979f03ce7dd", "a53691e3af13ab01de8454a3"),
    ("a0d2b2b65d43bd3daae723ad2f050247", "7a20fe52ed8666c90b3011de"),
    ("9868e808dffbf0553b34b64009b49232", "47c8808419ae117802a43a01"),
    ("9f67e362cf296c3b0681e00a9a3466d3", "5b37a6a6e6be0a3ad1bfa357"),
    ("3cdf0368b73eafb188d2f6e9e56d81f1", "f5980df4ecb9a0fee8261826"),
    ("7ca64e21fa04bf56f87e5d9642a73dc9", "6bebd2ebd05962adf089efd3"),
    ("4b6af13ede085e381c0e5b4a8be69d5f", "f66594ee1b11f05ba7888902"),
    ("297b9b1a0e47ec5155497ef1c3216b67", "9021be046d0a69e3e6b6d65f"),
    ("b5c157ef76964e76f8825397f4052a6a", "1252a57498659474062ee7f9"),
    ("bc62a91ea8b2b25bd2276fa61e418632", "319b20b16400efd7cfa6ce8f"),
    ("8d49a761bd284019b273a5a8ec922760", "41f40269b1aec66bf9ec3485"),
    ("fd5507ce3e1fdf9f20f48cc26e1799c7", "6546b26e40902259e8070a9b"),
    ("8618ea9e76ec0f09386e3f07ec8d149c", "8216a4f03f5920553915cdca"),
    ("d78adf6f76cb8a8d3ccaefa932e2b9af", "f22a39f69d979c080d123e1d"),
    ("072c5c70576b4a769f2fcb545fc88acb", "b803b30d80871cffde690c4a"),
    ("84cb5ffa6d032930713656eebaddcf2b", "82842b76ae32fd4f3b98fa0f"),
    ("e01d3baffd43c91475a0a224fafdfbea", "41bbb982e04140308da82a3d"),
    ("cdd5ebea2ec79cd2a4f8e1ec2b1e8409", "3a58a24a293edcce18dec191"),
    ("17d9e3642e5852b3c34e69f45f98b6f2", "ce778a26c6a55f81f8d860d9"),
    ("47a616c107a08aed26b1028f3a436698", "45e9689ab97a5b55e6c75e2b"),
    ("3c979814da5be0b57cf50cc20515c3d6", "9d2862afac38f7518492df72"),
    ("ccf64cdeb9167ecc9480d349de2fa9f8", "02d48b7c8877e7289106c686"),
    ("5d1c4a37b766b897e2d7bbd4e72760d2", "e0ff8106358f875e64e2dfd0"),
    ("b79fb050d2c06dae56114d081a048599", "2d4db286fe4abc0f8d720d3b"),
    ("497b8a08d31ccb2c3ebd7e64800b81f8", "5e4daafe6b4c85c26e89c5ed"),
    ("e5de0d18148a28e6975fa60a50ca853f", "304fb18133b61c1569f673b2"),
    ("24c65b7459fe34c01f0224df099861c8", "82568b596743ef2f677376ab"),
    ("3d30a2ab900404ebcbe71f1f88303206", "be244d7b15ac964322aa59b6"),
    ("4826aaff9c31385729dbbf634fdb3034", "0fe5df87b21fb9904d89d580"),
    ("5ac231482ff6a130953b2eb69facb325", "61e687079f86ea94a40f1316"),
    ("b02616e49668a966a9e09025b159afbc", "b9ef2961fd297d7e82d8f8a4"),
    ("0f02bb70a629aa203aea4af74116117a", "60cf9acf93aea4ad38ccce73"),
    ("9dbe2cddc2deeec07fe2b370fb564ad5", "c37aa253f82fe6dc0c0905dd"),
    ("7098eff60d5b4623e93a5d29a7f65a01", "0f23764f50d4ef1413415a37"),
    ("9636fff84838390a5d6ab088b659a260", "ce25370fa5f635c0ef9d7f04"),
    ("40697af0ef886aa633283034108be48c", "013599717e39a6f884837652"),
    ("97509a006969c14592be89933755feb1", "fb62c3273e5f89a66427dca4"),
    ("662d47b9d64a745de71783b89ef3bed4", "b6f50d90a74b9ec86f419723"),
    ("537bbbba78f28e78d00ade4476aadb0b", "088135946e989439c3b68dde"),
    ("217c01412ef65f773add59d9d582d528", "a37892cc9c4c2b409d1e4324"),
    ("6fbeabcbc6757235a35a93961c90a235", "d2dba7d4a9d4976d93efd60d"),
    ("76c6f79a4cb0ab6980e977b3d57a7b75", "5b7c2e94b7e895fb8f558c0d"),
    ("f23eee5920515a8270397eaa95693a04", "eb9150da4c6da2064b975ac0"),
    ("d7a2cb6d1a9d28c1bae31b48e26abe3b", "f6adabe9c42319465f55e17c"),
    ("8bccdd2abdc638b108e6e76f414f1770", "8fd3f229a5badbc15d76319d"),
    ("0035206e40ac22a5da1118aed7fcdff2", "b42b0f99b76275cefd3f1bf6"),
    ("9f5fbf287e17b98ac5041170cdf3f971", "b281dc0ac1a14904b7d8a013"),
    ("4afb280b98f2fcc25ee1d148a1d81186", "cb16dba98364eeba09aee474"),
    ("7c5521511795645ab4a294c0ede186b7", "b547643ea3f898a8eeb6f9c1"),
    ("443e69d05477702f35b97fda88b1564b", "20dd4d3a8bc7ba3981f6c363"),
    ("d3ac0968e6f73e990b43e9614ddbeebe", "d892868084476a2c89291553"),
    ("d844735d5262643f44dd8a01e99bcc06", "02fce2c1ffa7f8f5a5463a5f"),
    ("ef4bcee911259c5ba69e33b04878b4ff", "dc136478863d1a012dc36f23"),
    ("98b6cc99eaede4215643f8093d2858ad", "6cb4bf11b4949e830d2c65e5"),
    ("34702c31e2f6196a8cdd5eccbb9ea77f", "8cb46d95bde402ba7807aaea"),
    ("2736edc4817911b349486384e082c943", "ce7cca269d14c57988c21da7"),
    ("8e1308f6c60ffb71843d91484b4edd64", "332d02c5103c4161af1b03dc"),
    ("9df2548744c07854c0189a5322881ed9", "d734d74e6618f54b7eb2b104"),
    ("1f3f440e999eae4a6c428579159fb38e", "c7881c9dcb1710dfca187a03"),
    ("8eac0b08e92b42a6f89d7530690a5ab2", "ce3f1cb295e6f79e24b13fad"),
    ("082516e6ca8445837d8922bf86a504c9", "94ed44c2d1efb4c2ff14da9e"),
    ("26cd579ada2e60fd554a4cad016ee44e", "4621ab2d38947f1a8265ebc2"),
    ("263ab7f383a113103a12e0da0f5839c8", "9e353d48aa6cd0f592217dc2"),
    ("5ef4dd842a922f150f5ace90e44c541f", "81905b5726cb9cc73b2b56e2"),
    ("b8879d857999a3b2185967243eaf6bab", "057e901d3f2bf7a025273b27"),
    ("72e56ff51405d36638e9adab527ebf02", "9c7c7027cc43af9be8512c66"),
    ("e6349ab9c005937523f81263520f8aa2", "c37141ed5e6a7cf9a4094e40"),
    ("9b245f3bd3f714a5a4719ef244c62de6", "2798bc914e7ddecfae27e068"),
    ("958599bbd5fc34f3de3e8e3ae1be9f43", "66a1c87e24b44b458217fd2a"),
    ("2612e806a48630ce2b3af6a39072e3d5", "be356cd95193c8bf7aa08197"),
    ("e2accecc6a5f7747ab22dd5caed2db4b", "b82e215c6d28753f649ee297"),
    ("ad612fd6c0811481a0c0c1f7a4d8ba03", "103bc67c5fc716d488ffe7c2"),
    ("1627e03c4e201398925c599dd79cb091", "0cc6e5eb80a52340e6f4ec1d"),
    ("9e08d82f111df6134d186c20ceade3af", "a1e79e315d9964833101017c"),
    ("23351aebaa91c605a08e8f2f97b064ee", "9095f47f5814427eeb61679c"),
    ("1493860e8d98fdd3ad04258735ab3616", "991b80ddaad7d8779d905b0f"),
    ("215e28630b3898549bfba0ce02b5a2a3", "d251c41adf6c638b6a3158a3"),
    ("799cb710a154597b593551d13ea70955", "2a17f0072c122ba379ae904d"),
    ("b59261fd3fd86c677090c330ab8bc110", "d0da24a4780065f4c994f3ef"),
    ("27e6213146558d7954bd515fd5de4424", "269225499c1e72972e00af59"),
    ("0172ca31403ec2a2f39503077ef5efa8", "d22293f6b4bc5f9191612434"),
    ("fcd3758188716c12cef29635e8c97b38", "5b176cabdf3d353354f201f0"),
    ("4538cf45f66fe36e7b869ba12680e2bb", "dd8bd31355632b275f83cc31"),
    ("49d424221942a7604bf275df0a5e1acd", "8fd80f498427e7af41045cd1"),
    ("88227ff4792950daf87a86bdc658b5c1", "978dc9f595dff174e98baaa4"),
    ("f80f841bc2493a02d22b2fc04cbed8ef", "43b76ffca0b9dbee43093233"),
    ("c5a8e4b798e19f1c03d2ce3e941e837b", "21586119cc8f639e2471ce21"),
    ("741e10ec1ebd68e502c69ab52b8b932e", "632a3be069b1b87d0d1a7ce1"),
    ("b652c3d30f5b38c7187d12b91e74059e", "c73c2614cbdc06ed3348edc2"),
    ("335cfb22bc6f99286ff638134a6e0566", "22b7ce77d76bb99ee581c5c9"),
    ("cd9136a3ca2565685d01c8093e735780", "5ddf6701cd0c4f710275707c"),
    ("97f873ab92e02dc29d831369de11668e", "1dba8bab412de602d34caf90"),
    ("2f800168da91de369fdbd22f4ede0ef9", "0ea79c08c530c51e1b0710b2"),
    ("e95d20dad97c9f3d6877b3bf3355c67d", "9b71e3376e0f45d26d641056"),
    ("d1fd07796c9b950ec30ec14a3fca1f81", "8697418260f3dfef3c7201d7"),
    ("8487c0fb9e4f7867624c605592ec26c9", "55f40894178449207c1917da"),
    ("b0582938e670c897aa12c23dd0ccbcd8", "0240642493c74f487b8a9bc6"),
    ("590a6d1c32c09f7eaa44cc692ed27c8e", "8c791bde66891e5fe066caaf"),
    ("b8fdb0bcbe52c9170795d2f4c9ccafb4", "29664e73d649eaab85bae75b"),
    ("a3460b5584cdcc5b03b61c341a70ca65", "4e054c840b729fd9c5ac0a77"),
    ("eea798c94d213df105083b5921029749", "dd566a942af496d141a824db"),
    ("32df830adce1dac9ffaa980dbcd00b8c", "aa1a363241eafc6d3a8728a0"),
    ("268048f595d50943f3cc004aa51a82d5", "544c9a8a5433976081404e62"),
    ("75e5a69d86aa5edb6dc1267c6b2b8357", "019ae3d76084d71b1aff50f8"),
    ("28f5b9682d417fb1e11ebe925bdfa522", "dcbd8cb7d4a6ce8b57168b1c"),
    ("fbd1a55ee517be3f3795eeff2e4864de", "3cfbb2441cccc20f8cf4175f"),
    ("7a32ca0ba23943e65a600dea02fee297", "e136890e5cd764d1e09497f8"),
    ("766f0e74a9dd0f58ee5fac1c35ffc5cb", "18e561c2cb62056df5ed2835"),
    ("906ad50e40b97efa0dac3b6dc01eb564", "1260c441e69176dfbf902b95"),
    ("2e090a57e4d6818549a60ca60e717c2e", "eb9cc23109c278794e65c5a7"),
    ("8caa16baaa4cfadf9be53cf459427346", "a233bcae963d30e7a7f280aa"),
    ("7e50b2e3d165ace9c25e45630deb6c66", "f7f067fa23827a141ac12fc0"),
    ("f4c749c63395016046596be8efd3486c", "df56b02bfbf8236911720006"),
    ("ffdf9ffa85406d13b020e9564287efe4", "4ee58459a805b7eef2bd2ec9"),
    ("2009ad8a8cc262de0be1250276e6e8b7", "817201933095d3dcdeb3fd92"),
    ("2ed020323a9430dfa8c7151917695e2b", "f874871f7593d73f0e69d2eb"),
    ("0dcc5d5fa6ec6ab749b72df5afc6dfbb", "069c3cec9ccc0dd7837d0ec3"),
    ("5ad2870ced78aedf436947d37af76c72", "7c4f2dda405d3c82ace2dc82"),
    ("7029f34172b5bb0806b49cf4b385ac72", "203ce16fecc3c4a403c14867"),
    ("632e73d334719636d88f0d435dc0a760", "31e0957290f40b15dc48018e"),
    ("1bb1a4bbea9045f8583f03eb8b72fad8", "8722f24c8464bedbeea5120e"),
    ("c8b96143de5db07fd0c7b85ffc068d95", "008e5b4594bdb9df125bb2fa"),
    ("0bae7530011a3d4abb6fa49c82551ad3", "82e458d68332d563ff75e71d"),
    ("37ed341f7c7d968e28c53e370619f357", "67e5be1825fa9e6ea7ce6ec3"),
    ("5dfa9bd3912f217863f2812ddbbb0b36", "1f098db4a477d82ae5aebaa9"),
    ("5b006712d2396bc494372da577519266", "847b1f669528857107d22450"),
    ("9c8290db577a6eb88fd65a4c427ca523", "430bce9599586a470cc8f606"),
    ("81758d955090b2055a265865322737bf", "a780bf046e62da4553f45b4c"),
    ("5381601d1f8c21907b2aae7f2d9a87e3", "6df3c4a664b2c7edf6c92a52"),
    ("52db8d048bdad0542291429b80031d15", "9b0cd2b27423f98f0bfad386"),
    ("12f7eefb0160c98ffcbe96e9054d9fb7", "75cf02a9b476ca93354cee07"),
    ("6bbc23f0e04a05d9a195d5a3c4991428", "3853e5f59a76cefd4bf3480b"),
    ("4977964122e22a58af0093f23cfe65e7", "e9103154c83284778ce3fd33"),
    ("55ce29348d5057f1e18335e0b7c5c03f", "a8fd3b3d53eaba8dea73f1b7"),
    ("b3c11bb897db2a3ced6052aed578eed9", "308fd59b19c3d07276c756e9"),
    ("08112e215fa8f23a5379e9bbb06bd833", "cd7eca797553995edf302032"),
    ("9773096cc494c96771b195aefc5b98dc", "9386880b76d1cdc2b28cf657"),
    ("5ef7283f0902528c64b74911378c16b7", "b59949472458a0d47a056fbc"),
    ("27dc6cface1a5a131d6b01fec179750a", "09f93c493c0df4ce9c169d88"),
    ("99684a4b323707a6a5d9566761c7eecc", "2a25baedd1681a0a3e296d28"),
    ("c46d85f4619a62b4aa4f5eef99e66020", "66cf41e2023f7b07d1e3103f"),
    ("d8ac3558231a1298ac3d18fbc849ff5e", "f647023822c7c7a8b2f8ef00"),
    ("6be09a3b7beb6fd2a116717a5107db38", "22c2bdb7f4834ac4d8efe1f0"),
    ("ac3ec7854d5e4140cf0d79d4acfc41da", "db7d43674ba02d18b2f9730d"),
    ("7677c9c7799a1c89491589415da5fbd6", "136c7847527d773f6cfaf344"),
    ("b728096a675d4649cd2cb3b20d339015", "f3782e6e0fd7ae900c0c0d2d"),
    ("45835b969e62e37e116e87feb06579b7", "4c5f25b61ec5ce45ab2c708d"),
    ("ecd90aee05540b5afad3f2f601aecad3", "c241bd1b2e3b2c2ab6297328"),
    ("66180041ecd784d6b23e24eeb47daf31", "04e8a40dd99a718c0067bb1c"),
    ("8de20d25ad7d7344b3a7c8b27294e1a0", "6e9af59356518ec8451b4a8c"),
]


def test___pinned_laws___hashes_arrays_and_facts_unchanged() -> None:
    specs = pinned_specs()
    assert len(specs) == len(PINNED)
    for position, (spec, (expected_hash, expected_digest)) in enumerate(zip(specs, PINNED, strict=True)):
        assert spec.content_hash() == expected_hash, f"law {position}: content hash changed"
        assert compiled_digest(spec, compile_law(spec)) == expected_digest, (
            f"law {position}: compiled law changed"
        )


@pytest.mark.parametrize("position", [0, 2, 4, 5, 6, 7, 8])
def test___decoded_from_the_wire___same_hash_and_arrays_as_the_original(position: int) -> None:
    spec = pinned_specs()[position]
    data = codec.encode(Evaluate(id=1, eval_id="e1", law=spec))
    decoded = codec.decode_request(data)
    assert isinstance(decoded, Evaluate) and decoded.law is not None
    assert decoded.law == spec
    assert (decoded.law.content_hash(), compiled_digest(decoded.law, compile_law(decoded.law))) == PINNED[
        position
    ]


def test___copies_and_effective_laws___keep_their_hash() -> None:
    for spec in pinned_specs()[:40]:
        assert spec.model_copy().content_hash() == spec.content_hash()
        assert spec.effective().content_hash() == spec.content_hash()
